"""Learning benchmark: from recorded interactions to shopkeeper behaviour, measured.

Simulator (default shop, ``--interactions`` 178, default ASR noise, ground-truth tracks):

- ``stop_ari``: adjusted Rand index of the stop-location clusters of every stopped segment
  against the true stop place (the place the simulator says the person stopped at), pooled
  over roles (labels are role + place); ``stop_ari_by_role`` beside it.
- ``formation_accuracy``: per-frame formation (and its target) against the simulator's,
  frames where it has one.
- ``utterance_ami``: adjusted mutual information of the shopkeeper-utterance clusters
  against the true intents of those utterances (clusters fitted on recognised text, as
  ``netrobot train`` does); ``utterance_ami_intent_product`` against the true (intent,
  product) of each utterance (clusters keep answers about different products apart).
- ``accuracy``: spatial accuracy on held-out interactions (grouped 5-fold by interaction) of
  ``majority``, ``faithful_nb`` (the paper's) and ``improved``; ``sim_speech_similarity``.

Real data (``../shared/data/camera-shop-hh/interactions.csv``, grouped 5-fold by trial,
skipped when absent): ``real_spatial_accuracy`` (output formation and target),
``real_speech_similarity`` (TF-IDF cosine, 1-2-grams, sublinear tf, of what the robot says
and what the shopkeeper said, over the rows where the shopkeeper spoke) and
``real_speak_accuracy``, each for ``improved``, ``faithful_nb``, ``logreg``, ``knn_medoid``,
``nn_retrieval`` and ``majority`` (:func:`netrobot.learning.evaluation.cross_validate`, the
speech classes and their words from ``netrobot train``'s labeler, fitted per fold).

Scale: ``train_s`` and ``peak_rss_mb`` of ``ShopkeeperModel.fit`` at 1x, 10x and 100x the
simulated default corpus (rows repeated as new trials, each utterance with one word dropped
at random so they stay distinct), each in a fresh process so the peak is its own.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from netrobot import codec
from netrobot.geometry import Pose
from netrobot.learning.baselines import (
    FaithfulPredictor,
    MajorityPredictor,
    NearestNeighbourRetrieval,
)
from netrobot.learning.episodes import read_episode, rows_from_episode
from netrobot.learning.evaluation import CachedLabelers, cross_validate, sklearn_models
from netrobot.learning.formations import KIND_OF_TRUTH, FormationClassifier
from netrobot.learning.model import make_labeler
from netrobot.learning.predictor import ShopkeeperPredictor
from netrobot.learning.retrieval import KnnMedoidRetrieval
from netrobot.learning.rows import ActionPair, read_interactions_csv
from netrobot.learning.segmentation import segment
from netrobot.learning.stops import StopLocations
from netrobot.learning.utterances import UtteranceClusterer
from netrobot.recording.reader import read_messages
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import load_scenario

REAL = Path(__file__).resolve().parents[2] / "shared/data/camera-shop-hh/interactions.csv"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _truth(paths: list[Path]) -> dict[str, Any]:
    """Ground truth of a simulator recording: tracks, stop places, formations, intents."""
    tracks: dict[int, list[tuple[int, float, float, str, float | None]]] = defaultdict(list)
    places: dict[int, list[tuple[float, str]]] = defaultdict(list)
    formations: dict[int, tuple[str, str]] = {}
    intents: dict[str, str] = {}
    products: dict[str, str] = {}
    for m in read_messages(paths):
        if "/truth/" not in m.topic:
            continue
        s = codec.decode_json(m.data, m.schema_name)
        if "/truth/track/" in m.topic:
            tracks[s.track_id].append((s.stamp_ns, s.x, s.y, s.role, s.facing_angle_rad))
        elif "/truth/event/" in m.topic and s.event in ("enter", "stop"):
            places[s.track_id].append((s.stamp_ns / 1e9, s.place_to))
        elif "/truth/formation/" in m.topic:
            target = s.target.name.upper() if s.target else "NONE"
            formations[s.stamp_ns] = (KIND_OF_TRUTH[s.kind], target)
        elif "/truth/utterance/" in m.topic and s.role == "shopkeeper":
            intents[s.recognised_text] = s.intent
            products[s.recognised_text] = f"{s.intent}:{s.product or ''}"
    return {"tracks": tracks, "places": places, "formations": formations, "intents": intents,
            "intent_products": products}


def stop_ari(truth: dict[str, Any], scenario) -> dict[str, Any]:
    from sklearn.metrics import adjusted_rand_score

    stops: dict[str, list[tuple[float, float]]] = defaultdict(list)
    true_place: dict[str, list[str]] = defaultdict(list)
    for tid, samples in truth["tracks"].items():
        a = np.array([(ns * 1e-9, x, y) for ns, x, y, _, _ in samples])
        role = samples[0][3]
        for seg in segment(a[:, 0], a[:, 1:]):
            if seg.motion != "stopped":
                continue
            mid = (seg.start_s + seg.end_s) / 2
            prior = [p for t, p in truth["places"][tid] if t <= mid + 0.5]
            if prior:
                stops[role].append((seg.x, seg.y))
                true_place[role].append(prior[-1])
    model = StopLocations(scenario.site.place_positions()).fit(stops)
    by_role = {r: adjusted_rand_score(true_place[r], model.predict(r, stops[r])) for r in stops}
    pooled_true = [f"{r}:{p}" for r in stops for p in true_place[r]]
    pooled = [f"{r}:{c}" for r in stops for c in model.predict(r, stops[r])]
    return {"stop_ari": round(float(adjusted_rand_score(pooled_true, pooled)), 4),
            "stop_ari_by_role": {r: round(float(v), 4) for r, v in by_role.items()},
            "stop_segments": sum(len(v) for v in stops.values())}


def formation_accuracy(truth: dict[str, Any], scenario) -> float:
    poses: dict[int, dict[str, Pose]] = defaultdict(dict)  # by exact stamp: same instant
    for samples in truth["tracks"].values():
        for ns, x, y, role, facing in samples:
            poses[ns][role] = Pose(x, y, facing)
    classifier = FormationClassifier(scenario.site.product_positions())
    ok = n = 0
    for ns in sorted(truth["formations"]):
        kind, target = truth["formations"][ns]
        found = classifier.step(ns / 1e9, poses[ns].get("customer"), poses[ns].get("shopkeeper"))
        if kind == "NONE":
            continue
        n += 1
        ok += found.kind == kind and (kind != "PRESENT_X" or found.target == target)
    return round(ok / max(n, 1), 4)


def utterance_ami(rows: list[ActionPair], truth: dict[str, dict[str, str]]) -> dict[str, float]:
    """AMI of ``netrobot train``'s clusters against each true labelling of the utterances."""
    from sklearn.metrics import adjusted_mutual_info_score

    said = [r for r in rows if r.shopkeeper_speech in truth["intents"]]
    texts = [r.shopkeeper_speech for r in said]
    labels = UtteranceClusterer().fit(texts).labels_
    return {name: round(float(adjusted_mutual_info_score([truth[key][t] for t in texts],
                                                         labels)), 4)
            for name, key in (("utterance_ami", "intents"),
                              ("utterance_ami_intent_product", "intent_products"))}


def compare(rows: list[ActionPair], *, with_baselines: bool) -> dict[str, dict[str, float]]:
    """Grouped 5-fold spatial accuracy, speech similarity and speak accuracy of each model,
    every model on the same folds and the same fitted labeler per fold."""
    models: dict[str, Any] = {"majority": MajorityPredictor, "faithful_nb": FaithfulPredictor,
                              "improved": ShopkeeperPredictor}
    if with_baselines:
        models["logreg"] = sklearn_models()["logistic_regression"]
        models["knn_medoid"] = KnnMedoidRetrieval
        models["nn_retrieval"] = NearestNeighbourRetrieval
    labelers = CachedLabelers(make_labeler)
    out: dict[str, dict[str, float]] = {}
    for name, make in models.items():
        t0 = time.perf_counter()
        res = cross_validate(rows, make, 5, make_labeler=labelers)
        out[name] = {"spatial": round(res["spatial_accuracy"], 4),
                     "speech": round(res["speech_similarity"], 4),
                     "speak": round(res["speak_accuracy"], 4)}
        log(f"  {name}: {out[name]} ({time.perf_counter() - t0:.0f} s)")
    return out


def scaled_rows(rows: list[ActionPair], factor: int, seed: int = 0) -> list[ActionPair]:
    import msgspec

    rng = random.Random(seed)

    def vary(text: str) -> str:
        words = text.split()
        if len(words) > 2:
            del words[rng.randrange(len(words))]
        return " ".join(words)

    out = list(rows)
    for k in range(1, factor):
        out += [msgspec.structs.replace(
            r, trial=f"{r.trial}x{k}", customer_speech=vary(r.customer_speech),
            shopkeeper_speech=vary(r.shopkeeper_speech)) for r in rows]
    return out


def _fit_child(csv_path: str, factor: int) -> None:
    """In a fresh process: fit at one scale, print seconds and peak RSS."""
    from netrobot.learning.model import ShopkeeperModel

    rows = scaled_rows(read_interactions_csv(csv_path), factor)
    t0 = time.perf_counter()
    ShopkeeperModel().fit(rows)
    train_s = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"rows": len(rows), "train_s": round(train_s, 2),
                      "peak_rss_mb": round(peak_mb, 1)}))


def scale(rows: list[ActionPair], factors: list[int]) -> dict[str, Any]:
    from netrobot.learning.rows import write_interactions_csv

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "corpus.csv"
        write_interactions_csv(rows, path)
        for f in factors:
            log(f"  training at {f}x ...")
            done = subprocess.run([sys.executable, __file__, "--fit-child", str(path), str(f)],
                                  capture_output=True, text=True, check=True)
            out[f"{f}x"] = json.loads(done.stdout.strip().splitlines()[-1])
            log(f"    {out[f'{f}x']}")
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--interactions", type=int, default=178)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--scales", default="1,10,100", help="corpus multiples to time training at")
    p.add_argument("--real", type=Path, default=REAL,
                   help="the real interactions CSV (skipped when absent)")
    p.add_argument("--fit-child", nargs=2, metavar=("CSV", "FACTOR"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.fit_child:
        _fit_child(args.fit_child[0], int(args.fit_child[1]))
        return
    scenario = load_scenario("camera-shop")
    result: dict[str, Any] = {"interactions": args.interactions}
    with tempfile.TemporaryDirectory() as tmp:
        log(f"simulating {args.interactions} interactions ...")
        sim = simulate_to_mcap(scenario, Path(tmp) / "sim.mcap", interactions=args.interactions,
                               seed=args.seed, progress=True)
        paths = [Path(x) for x in sim.paths]
        log("ground truth, stops, formations ...")
        truth = _truth(paths)
        result.update(stop_ari(truth, scenario))
        result["formation_accuracy"] = formation_accuracy(truth, scenario)
        log("recording -> action pairs ...")
        episode = read_episode(paths, tracks="truth", progress=True)  # the simulator's
        rows, _ = rows_from_episode(episode, scenario.site)
    result["sim_rows"] = len(rows)
    result.update(utterance_ami(rows, truth))
    log("simulated data, grouped 5-fold ...")
    sim_cmp = compare(rows, with_baselines=False)
    result["accuracy"] = {k: v["spatial"] for k, v in sim_cmp.items()}
    result["sim_speech_similarity"] = {k: v["speech"] for k, v in sim_cmp.items()}
    if args.real.is_file():
        log("real data, grouped 5-fold ...")
        real_cmp = compare(read_interactions_csv(args.real), with_baselines=True)
        result["real_spatial_accuracy"] = {k: v["spatial"] for k, v in real_cmp.items()}
        result["real_speech_similarity"] = {k: v["speech"] for k, v in real_cmp.items()}
        result["real_speak_accuracy"] = {k: v["speak"] for k, v in real_cmp.items()}
    log("training time and memory at scale ...")
    result["scale"] = scale(rows, [int(f) for f in args.scales.split(",") if f])
    result["train_s"] = {k: v["train_s"] for k, v in result["scale"].items()}
    result["peak_rss_mb"] = {k: v["peak_rss_mb"] for k, v in result["scale"].items()}
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
