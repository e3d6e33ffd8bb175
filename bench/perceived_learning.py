"""Learning from the sensor network's own output against learning from ground truth, on the
same simulated interactions (issue 15).

The narrowed camera shop (price and zoom, as ``bench/answers.py``) with the default
recogniser noise: ``--train`` interactions to learn from, ``--test`` others (another seed)
for the answers. The same simulation is read three ways:

- ``truth``: the simulator's ground-truth tracks and roles (the baseline);
- ``perceived``: full perception: depth rendered for every sensor with someone in view,
  the real detector (one process per sensor group), the real tracker, the speaker
  association; people, roles and trials from :mod:`netrobot.learning.people`;
- ``sensor_model``: the same, with each sensor's detections from the detection-level sensor
  model (what ``netrobot demo`` trains on) instead of render + detect.

Per block: ``stop_ari`` (adjusted Rand index of every stop's learned location, role + place,
against the place the simulator says the nearest true person stopped at), ``formation_accuracy``
(the formation the online builder holds, at every frame the simulator has one),
``role_accuracy`` (share of track time given the true role of the person nearest),
``pair_recall`` (share of the truth's action pairs found with the same customer action and
shopkeeper response, labels named by one stop model), ``right_answer_rate`` (as
``bench/answers.py``, of the model trained on that block, on its held-out rows).
``fragmentation``: tracks per true person before and after stitching; ``perceive_frames_per_s``
(``netrobot perceive``'s detectors on every core) and ``single_process_frames_per_s`` on one
recording of depth; ``detector_errors`` and ``sensor_model_errors``: position error, miss and
false-positive rates of the real detector and of the sensor model on the same people.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from answers import NARROW_INTENTS, _score
from sklearn.metrics import adjusted_rand_score

from netrobot import codec
from netrobot.demo.perceived import simulate_perceived
from netrobot.learning.episodes import (
    Episode,
    FormationTimeline,
    observe,
    read_episode,
    rows_from_episode,
    segment_tracks,
)
from netrobot.learning.formations import KIND_OF_TRUTH
from netrobot.learning.model import ShopkeeperModel, read_inputs
from netrobot.learning.online import OnlineRows
from netrobot.learning.people import People
from netrobot.learning.rows import ActionPair
from netrobot.messages import PersonDetections
from netrobot.perception.batch import detect_depth
from netrobot.recording.reader import read_messages
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.depth import PersonPose
from netrobot.sim.detections import DetectionModel
from netrobot.sim.scenario import Scenario, load_scenario

RATE_HZ = 7.5
"""Sensor frames per second of both sensor paths (the tracker's time-outs follow it)."""
MATCH_M = 0.5


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- ground truth (scoring only) -------------------------------------------------------------
class Truth:
    """What the simulator knows of a recording: people by stamp, stop places, formations."""

    def __init__(self, path: Path) -> None:
        self.at: dict[int, list[tuple[int, float, float, str, float]]] = defaultdict(list)
        self.places: dict[int, list[tuple[float, str]]] = defaultdict(list)
        self.formations: dict[int, tuple[str, str]] = {}
        for m in read_messages([path], topics=["netrobot/*/truth/**"]):
            s = codec.decode_json(m.data, m.schema_name)
            if "/truth/track/" in m.topic:
                self.at[s.stamp_ns].append((s.track_id, s.x, s.y, s.role, s.height_m))
            elif "/truth/event/" in m.topic and s.event in ("enter", "stop"):
                self.places[s.track_id].append((s.stamp_ns / 1e9, s.place_to))
            elif "/truth/formation/" in m.topic:
                target = s.target.name.upper() if s.target else "NONE"
                self.formations[s.stamp_ns] = (KIND_OF_TRUTH[s.kind], target)
        self.stamps = np.array(sorted(self.at))
        self.people = {p[0] for v in self.at.values() for p in v}

    def nearest(self, stamp_ns: int, x: float, y: float) -> tuple[int, str] | None:
        """(person, role) of the true person nearest (x, y) at the frame nearest the stamp."""
        i = int(np.clip(np.searchsorted(self.stamps, stamp_ns), 0, len(self.stamps) - 1))
        if i > 0 and abs(self.stamps[i - 1] - stamp_ns) < abs(self.stamps[i] - stamp_ns):
            i -= 1
        best = min(self.at[int(self.stamps[i])], key=lambda p: math.hypot(p[1] - x, p[2] - y),
                   default=None)
        if best is None or math.hypot(best[1] - x, best[2] - y) > MATCH_M:
            return None
        return best[0], best[3]

    def place(self, person: int, t_s: float) -> str | None:
        prior = [p for t, p in self.places[person] if t <= t_s + 0.5]
        return prior[-1] if prior else None


# -- the figures -------------------------------------------------------------------------------
def stop_ari(episode: Episode, stops, truth: Truth) -> float:
    true_labels, found = [], []
    for track in episode.tracks.values():
        for seg in track.segments:
            if seg.motion != "stopped" or track.role not in stops.centres_:
                continue
            mid = (seg.start_s + seg.end_s) / 2
            who = truth.nearest(episode.t0_ns + round(mid * 1e9), seg.x, seg.y)
            place = truth.place(who[0], (episode.t0_ns / 1e9) + mid) if who else None
            if who is None or place is None:
                continue
            true_labels.append(f"{who[1]}:{place}")
            found.append(f"{track.role}:{stops.label(seg.x, seg.y, track.role)}")
    return round(float(adjusted_rand_score(true_labels, found)), 4) if found else 0.0


def formation_accuracy(episode: Episode, scenario: Scenario, stops, truth: Truth) -> float:
    builder = OnlineRows(scenario.site.product_positions(), stops=stops)
    observe(episode, builder)
    held = FormationTimeline([(ns, f) for ns, f in builder.formation_changes])
    ok = n = 0
    for ns, (kind, target) in sorted(truth.formations.items()):
        if kind == "NONE":
            continue
        found = held.at(ns)
        n += 1
        ok += found.kind == kind and (kind != "PRESENT_X" or found.target == target)
    return round(ok / max(n, 1), 4)


def role_accuracy(episode: Episode, truth: Truth) -> float:
    right = n = 0
    for track in episode.tracks.values():
        for t, (x, y) in zip(track.t.tolist(), track.xy.tolist(), strict=True):
            who = truth.nearest(episode.t0_ns + round(t * 1e9), x, y)
            if who is not None:
                n += 1
                right += who[1] == track.role or (who[1] == "shopkeeper" and track.role == "robot")
    return round(right / max(n, 1), 4)


def _response(r: ActionPair) -> tuple[str, ...]:
    return (r.out_formation, r.out_formation_target, r.out_shopkeeper_to, r.shopkeeper_speech)


def _action(r: ActionPair) -> tuple[str, ...]:
    return (r.customer_from, r.customer_to, r.customer_speech)


def pair_recall(found: list[ActionPair], found_t0: dict[str, float],
                truth_rows: list[ActionPair], truth_t0: dict[str, float]) -> float:
    """Share of truth pairs with a found pair of the trial starting within 5 s of theirs,
    within 1.5 s of them, same customer action and same response."""
    by_trial: dict[str, list[ActionPair]] = defaultdict(list)
    for r in found:
        by_trial[r.trial].append(r)
    hit = 0
    for r in truth_rows:
        start = truth_t0[r.trial]
        trials = [k for k, t0 in found_t0.items() if abs(t0 - start) < 5.0]
        t = start + r.timestamp_s
        hit += any(abs(found_t0[k] + f.timestamp_s - t) <= 1.5 and _action(f) == _action(r)
                   and _response(f) == _response(r) for k in trials for f in by_trial[k])
    return round(hit / max(len(truth_rows), 1), 4)


def _trial_starts(episode: Episode) -> dict[str, float]:
    builder = OnlineRows({})
    observe(episode, builder)
    return {i.interaction_id.upper(): i.start_ns / 1e9 for i in builder.ended}


def fragmentation(path: Path, scenario: Scenario, truth: Truth) -> dict[str, float]:
    """Confirmed tracks (of at least 1 s) per true person, before and after stitching."""
    raw = read_episode([path], site=None, people=People(rejoin_s=-1.0, overlap_s=-1.0))
    stitched = read_episode([path], site=scenario.site)

    def per_person(episode: Episode) -> float:
        owner = Counter()
        for track in episode.tracks.values():
            if len(track.t) < 2 or track.t[-1] - track.t[0] < 1.0:
                continue
            votes = Counter(truth.nearest(episode.t0_ns + round(t * 1e9), x, y)
                            for t, (x, y) in zip(track.t.tolist(), track.xy.tolist(),
                                                 strict=True))
            votes.pop(None, None)
            if votes:
                owner[votes.most_common(1)[0][0][0]] += 1
        return round(sum(owner.values()) / max(len(truth.people), 1), 4)

    return {"before": per_person(raw), "after": per_person(stitched)}


def detection_errors(path: Path, scenario: Scenario, truth: Truth) -> dict[str, float]:
    """Position RMSE (m) of detections matched to a true head within 0.3 m, the share of
    true people in a sensor's view not detected, false detections per frame."""
    views = {s.id: DetectionModel(scenario.site, s) for s in scenario.site.sensors}
    err2, matched, missed, in_view, false, frames = 0.0, 0, 0, 0, 0, 0
    for m in read_messages([path], topics=["netrobot/*/perception/detections/*"]):
        d = codec.decode_json(m.data, m.schema_name)
        assert isinstance(d, PersonDetections)
        people = truth.at.get(d.stamp_ns)
        if people is None:
            continue
        frames += 1
        seen = views[d.sensor_id].in_view([PersonPose(x, y, 0.0, h) for _, x, y, _, h in people])
        free = list(d.detections)
        for p in seen:
            in_view += 1
            best = min(free, key=lambda q: math.hypot(q.x - p.x, q.y - p.y), default=None)
            if best is None or math.hypot(best.x - p.x, best.y - p.y) > 0.3:
                missed += 1
                continue
            free.remove(best)
            matched += 1
            err2 += (best.x - p.x) ** 2 + (best.y - p.y) ** 2
        false += sum(all(math.hypot(q.x - x, q.y - y) > MATCH_M for _, x, y, _, _ in people)
                     for q in free)
    return {"position_rmse_m": round(math.sqrt(err2 / max(matched, 1)), 4),
            "miss_rate": round(missed / max(in_view, 1), 4),
            "false_per_frame": round(false / max(frames, 1), 5),
            "frames": frames}


# -- one block ------------------------------------------------------------------------------
def block(train: Path, test: Path, scenario: Scenario, tracks: str, truth: Truth,
          truth_rows: list[ActionPair] | None, truth_t0: dict[str, float] | None,
          truth_stops) -> tuple[dict[str, float], list[ActionPair], dict[str, float], Any]:
    site = scenario.site
    data = read_inputs([str(train)], site, tracks=tracks)
    log(f"{tracks} ({train.name}): {data.summary()}")
    episode = read_episode([train], tracks=tracks, site=site)
    segment_tracks(episode)
    rows_same_stops, _ = rows_from_episode(read_episode([train], tracks=tracks, site=site), site,
                                           stops=truth_stops or data.stops)
    t0 = _trial_starts(read_episode([train], tracks=tracks, site=site))
    model = ShopkeeperModel(kind="improved", site=site.name, stops=data.stops).fit(data.rows)
    held_out = read_inputs([str(test)], site, stops=data.stops, tracks=tracks).rows
    right, n = _score(scenario, model, held_out, lambda q: q.utterance)
    out = {
        "stop_ari": stop_ari(episode, data.stops, truth),
        "formation_accuracy": formation_accuracy(episode, scenario, data.stops, truth),
        "role_accuracy": role_accuracy(episode, truth),
        "pair_recall": (1.0 if truth_rows is None else
                        pair_recall(rows_same_stops, t0, truth_rows, truth_t0 or {})),
        "right_answer_rate": round(right / n, 4) if n else None,
        "pairs": len(data.rows), "trials": len({r.trial for r in data.rows}),
        "people": len(data.people), "questions": n,
    }
    return out, rows_same_stops, t0, data.stops


def frames_per_s(scenario: Scenario, tmp: Path, seed: int) -> dict[str, float]:
    """``netrobot perceive``'s detectors over one recording of depth: every core, one."""
    path = tmp / "depth.mcap"
    simulate_to_mcap(scenario, path, interactions=1, seed=seed, depth=True, in_view_only=True,
                     rate_hz=RATE_HZ, progress=False)
    _, n_all, s_all, workers = detect_depth([path], scenario.site, workers=os.cpu_count())
    _, n_one, s_one, _ = detect_depth([path], scenario.site, workers=1)
    path.unlink()
    return {"perceive_frames_per_s": round(n_all / s_all, 1),
            "single_process_frames_per_s": round(n_one / s_one, 1),
            "perceive_workers": workers, "depth_frames": n_all}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--train", type=int, default=30, help="Interactions to learn from.")
    p.add_argument("--test", type=int, default=10, help="Held-out interactions (answers).")
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--workers", type=int, default=os.cpu_count())
    args = p.parse_args(argv)
    scenario = load_scenario("camera-shop").narrowed(NARROW_INTENTS, perfect_asr=False)
    started = time.perf_counter()
    result: dict[str, Any] = {"interactions": args.train, "held_out": args.test,
                              "rate_hz": RATE_HZ}
    with tempfile.TemporaryDirectory(prefix="netrobot-perceived-") as tmp_name:
        tmp = Path(tmp_name)
        runs: dict[str, tuple[Path, Path]] = {}
        for sensors in ("model", "depth"):
            paths = []
            for name, n, seed in (("train", args.train, args.seed),
                                  ("test", args.test, args.seed + 1000)):
                log(f"simulating {n} {name} interactions, sensors {sensors} ...")
                t0 = time.perf_counter()
                _, run = simulate_perceived(scenario, tmp / f"{sensors}-{name}.mcap",
                                            interactions=n, seed=seed, sensors=sensors,
                                            rate_hz=RATE_HZ, workers=args.workers)
                log(f"  {time.perf_counter() - t0:.0f} s, {run.frames} depth frames")
                paths.append(run.paths[0])
            runs[sensors] = (paths[0], paths[1])
        train_truth = Truth(runs["depth"][0])
        log("truth ...")
        result["truth"], truth_rows, truth_t0, truth_stops = block(
            *runs["depth"], scenario, "truth", train_truth, None, None, None)
        for name, sensors in (("perceived", "depth"), ("sensor_model", "model")):
            log(f"{name} ...")
            result[name], *_ = block(*runs[sensors], scenario, "perception",
                                     Truth(runs[sensors][0]), truth_rows, truth_t0,
                                     truth_stops)
        result["fragmentation"] = fragmentation(runs["depth"][0], scenario, train_truth)
        result["sensor_model_fragmentation"] = fragmentation(runs["model"][0], scenario,
                                                             Truth(runs["model"][0]))
        result["detector_errors"] = detection_errors(runs["depth"][0], scenario, train_truth)
        result["sensor_model_errors"] = detection_errors(runs["model"][0], scenario,
                                                         Truth(runs["model"][0]))
        log("frames per second ...")
        result.update(frames_per_s(scenario, tmp, args.seed + 2000))
    result["cores"] = os.cpu_count()
    result["load_average"] = round(os.getloadavg()[0], 1)
    result["wall_s"] = round(time.perf_counter() - started, 1)
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
