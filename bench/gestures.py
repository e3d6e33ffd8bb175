"""Body-cue benchmark: gestures, pointing, taught poses, repetitions, and the silent decline.

Simulated users (:class:`~netrobot.sim.body.BodyStyle`: amplitude, tempo, handedness, pose
habits) split into training users and **users never seen in training**:

- ``gesture_accuracy`` per class (nod, shake, point): of the test users' clips of that
  gesture, the share whose first recognised gesture (streaming, as the service runs) is it;
  ``false_gesture_rate``: the share of their clips of motion that is no gesture (standing,
  glances, looking down, a hand to the face, a look elsewhere) where any gesture is reported.
- ``pointed_object_accuracy``: of the test pointing clips recognised as pointing, the share
  whose cone meets the product pointed at.
- ``pose_accuracy_leave_users_out``: taught poses (frames labelled by the speech grammar)
  of each user predicted by a classifier trained on the other users; beside it
  ``pose_accuracy_within_users``: held-out frames of users also in training (the gap the
  pose-teaching paper warns about).
- ``repetition_count_error``: mean absolute error of counted nods (head pitch) and shakes
  (head yaw) against the cycles made, on 1-3 repeated gestures at 30 Hz.
- ``silent_decline_repeat_rate`` = ``{with_gestures, without_gestures}``: the closed loop
  (simulated shop, learned services, robot client on in-process Zenoh peers) with customers
  who decline the robot's offer by a head shake alone and then browse another product:
  the share of them offered help again. Same model, same customers, the gesture service on
  or off.

Baselines in the same run: for the gesture figures, the recogniser without filler models,
rejecting by the absolute and relative thresholds only as the paper does
(``baseline_thresholds_only``); for the poses, the within-user figure; for the silent
decline, the same loop without the gesture service.

The last stdout line is one JSON object; progress goes to stderr. ``--quick`` for a small
run while developing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # 6 x 6 matrices: BLAS threads only contend

import numpy as np

from netrobot.demo.body import GESTURES, clips_of, training_set
from netrobot.perception.body import skeleton_frame
from netrobot.perception.gestures import GestureRecognizer, GestureTracker
from netrobot.perception.pointing import display_targets, pointed_target
from netrobot.perception.teaching import (
    count_repetitions,
    label_frames,
    leave_users_out,
    periodic_signal,
    within_users,
)
from netrobot.sim.body import POSE_NAMES
from netrobot.sim.body_clips import clip, users
from netrobot.sim.scenario import load_scenario


def log(*args: object) -> None:
    print(*args, file=sys.stderr, flush=True)


def recognised(recognizer: GestureRecognizer, c) -> list:
    tracker = GestureTracker(recognizer, 1)
    events = [e for s in c.skeletons for e in tracker.update(skeleton_frame(s))]
    return [e for e in events if e.label != "none"]


def gesture_figures(recognizer: GestureRecognizer, test, site) -> dict:
    targets = display_targets(site)
    right: Counter[str] = Counter()
    total: Counter[str] = Counter()
    fooled = negatives = pointed = pointed_right = 0
    for c in test:
        got = recognised(recognizer, c)
        if c.kind in GESTURES:
            total[c.kind] += 1
            right[c.kind] += bool(got) and got[0].label == c.kind
            if c.kind == "point" and got and got[0].label == "point":
                pointed += 1
                target = pointed_target(got[0].frames, targets)
                pointed_right += target is not None and target.name == c.target
        else:
            negatives += 1
            fooled += bool(got)
    return {
        "gesture_accuracy": {k: round(right[k] / max(total[k], 1), 4) for k in GESTURES},
        "false_gesture_rate": round(fooled / max(negatives, 1), 4),
        "pointed_object_accuracy": round(pointed_right / max(pointed, 1), 4),
        "test_clips": {k: total[k] for k in GESTURES} | {"no_gesture": negatives},
    }


def pose_figures(site, n_users: int, rng) -> dict:
    data = []
    for u, style in enumerate(users(n_users, rng)):
        for _ in range(2):
            for p, name in enumerate(POSE_NAMES):
                c = clip(site, style, "pose", rng, user=u, pose=p)
                frames = [skeleton_frame(s) for s in c.skeletons]
                said = [(c.start_ns + 500_000_000, f"this is {name}"),
                        (c.end_ns - 300_000_000, "next pose")]
                data += label_frames(frames, said, user=f"user-{u}")
    return {"pose_accuracy_leave_users_out": round(leave_users_out(data), 4),
            "pose_accuracy_within_users": round(within_users(data), 4),
            "pose_frames": len(data), "pose_users": n_users}


def repetition_figures(site, n_users: int, rng) -> dict:
    errors = []
    for style in users(n_users, rng):
        for kind in ("nod", "shake"):
            for repeat in (1, 2, 3):
                c = clip(site, style, kind, rng, repeat=repeat, rate_hz=30.0)
                signal = periodic_signal([skeleton_frame(s) for s in c.skeletons], kind)
                errors.append(abs(count_repetitions(signal, 30.0) - c.repetitions))
    return {"repetition_count_error": round(float(np.mean(errors)), 4),
            "repetition_clips": len(errors)}


def silent_declines(recognizer: GestureRecognizer, customers: int, train_interactions: int,
                    speed: float) -> dict:
    """The closed loop with and without the gesture service (module docstring)."""
    import msgspec

    from netrobot.bus.local import local_peers
    from netrobot.cli.body import recording_cues
    from netrobot.demo.closed_loop import closed_loop
    from netrobot.learning.model import ShopkeeperModel, read_inputs
    from netrobot.sim.batch import simulate_to_mcap
    from netrobot.sim.robot_customer import CustomerPlan, Visit

    shop = load_scenario("camera-shop").narrowed(("ask_price", "ask_zoom"))
    # shopkeepers who are ignored offer again at the next product: half the offers are
    # ignored here, so that the model learns it (and what a shake means instead)
    teaching = msgspec.structs.replace(shop, behaviour=msgspec.structs.replace(
        shop.behaviour, p_ignore_offer=0.5, p_decline_help=0.5, proactive_share=0.8,
        p_silent_decline=0.4))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        [recording] = simulate_to_mcap(teaching, Path(tmp) / "train.mcap",
                                       interactions=train_interactions, seed=11,
                                       progress=False, skeletons=True).paths
        data = read_inputs([str(recording)], shop.site, cues=lambda files: recording_cues(
            files, recognizer, shop.site, track_kind="truth"))
        log(f"training rows {len(data.rows)} "
            f"({Counter(r.customer_gesture for r in data.rows)}) "
            f"in {time.perf_counter() - t0:.0f} s")
        model = ShopkeeperModel(kind="improved", site=shop.site.name,
                                stops=data.stops).fit(data.rows)
    offers = {o.lower() for o in shop.dialogue.offers_help}
    products = [d.product for d in shop.site.displays]
    plans = [CustomerPlan((Visit(products[i % 3], decline=True, decline_by="silent_shake",
                                 browse_s=3.0),
                           Visit(products[(i + 1) % 3], decline=True,
                                 decline_by="silent_shake", browse_s=6.0)), farewell=False)
             for i in range(customers)]
    out = {}
    for name, gestures in (("with_gestures", recognizer), ("without_gestures", None)):
        repeated = declined = 0
        t0 = time.perf_counter()
        with local_peers(3, site=shop.site.name) as sessions, closed_loop(
                sessions, shop, model, plans, speed=speed, seed=5, gestures=gestures) as loop:
            if not loop.world.wait_finished(120 + 60 * customers):
                raise RuntimeError("the closed loop did not finish")
        said = loop.world.hearing.said
        for number in range(customers):
            declines = [e for e in loop.world.exchanges
                        if e.intent == "decline" and e.t_s >= 0 and _customer_of(loop, e)
                        == number]
            if not declines:
                continue
            declined += 1
            first = declines[0].t_s
            end = declines[-1].t_s + 12.0
            repeated += any(first < t <= end and any(o in text.lower() for o in offers)
                            for t, _, text in said)
            log(f"  {name} customer {number}: declined at {first:.1f} s; robot said "
                f"{[(round(t, 1), text) for t, _, text in said if t > first - 8 and t <= end]}")
        out[name] = round(repeated / max(declined, 1), 4)
        out[f"{name}_declined"] = declined
        log(f"{name}: {repeated}/{declined} offered help again "
            f"({time.perf_counter() - t0:.0f} s)")
    return out


def _customer_of(loop, exchange) -> int:
    """Which customer (plan number) made an exchange: the one in the shop at its time."""
    customers = [i for i, (t0, t1) in enumerate(_spans(loop)) if t0 <= exchange.t_s <= t1]
    return customers[0] if customers else -1


def _spans(loop) -> list[tuple[float, float]]:
    """Each customer's time in the shop, from the simulated frames."""
    spans: dict[int, list[float]] = {}
    for frame in loop.world.frames:
        for p in frame.people:
            if p.role == "customer":
                spans.setdefault(p.id, [frame.t_s, frame.t_s])[1] = frame.t_s
    return [tuple(v) for _, v in sorted(spans.items())]  # type: ignore[misc]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="A small run for development.")
    parser.add_argument("--train-users", type=int, default=10)
    parser.add_argument("--test-users", type=int, default=8)
    parser.add_argument("--per", type=int, default=6, help="Clips per kind and user.")
    parser.add_argument("--customers", type=int, default=6)
    parser.add_argument("--train-interactions", type=int, default=60)
    parser.add_argument("--speed", type=float, default=8.0)
    parser.add_argument("--no-loop", action="store_true", help="Skip the closed loop.")
    parser.add_argument("--only-loop", action="store_true", help="Only the closed loop.")
    args = parser.parse_args()
    if args.quick:
        args.train_users, args.test_users, args.per = 5, 3, 3
        args.customers, args.train_interactions = 2, 20
    site = load_scenario("camera-shop").site
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    train = clips_of(site, users(args.train_users, rng), rng, per=args.per)
    test = clips_of(site, users(args.test_users, np.random.default_rng(99)),
                    np.random.default_rng(98), per=args.per, rates_hz=(10.0, 15.0, 30.0))
    windows, labels, negatives = training_set(train)
    log(f"{len(train)} training clips, {len(test)} test clips "
        f"({time.perf_counter() - t0:.0f} s)")
    t0 = time.perf_counter()
    recognizer = GestureRecognizer().fit(windows, labels, negatives)
    fit_s = time.perf_counter() - t0
    log(f"fitted in {fit_s:.0f} s: states {recognizer.states_}")
    result: dict = {"train_users": args.train_users, "test_users": args.test_users,
                    "hmm_states": recognizer.states_, "fit_s": round(fit_s, 1)}
    if not args.only_loop:
        result |= gesture_figures(recognizer, test, site)
        baseline = GestureRecognizer().fit(windows, labels)  # the paper's: thresholds only
        result["baseline_thresholds_only"] = gesture_figures(baseline, test, site)
        result |= pose_figures(site, args.train_users, np.random.default_rng(1))
        result |= repetition_figures(site, args.test_users, np.random.default_rng(2))
        log({k: v for k, v in result.items() if k != "baseline_thresholds_only"})
    if not args.no_loop:
        result["silent_decline_repeat_rate"] = silent_declines(
            recognizer, args.customers, args.train_interactions, args.speed)
    if args.only_loop:
        print(json.dumps(result))
        return
    result["bar_met"] = {
        "nod_shake_0.95": min(result["gesture_accuracy"]["nod"],
                              result["gesture_accuracy"]["shake"]) >= 0.95,
        "point_0.85": result["gesture_accuracy"]["point"] >= 0.85,
        "pointed_object_0.9": result["pointed_object_accuracy"] >= 0.9,
        "false_gestures_0.05": result["false_gesture_rate"] <= 0.05,
        "poses_0.9": result["pose_accuracy_leave_users_out"] >= 0.9,
        "repetitions_0.5": result["repetition_count_error"] <= 0.5,
    }
    if "silent_decline_repeat_rate" in result:
        r = result["silent_decline_repeat_rate"]
        result["bar_met"]["silent_decline_half"] = (
            r["with_gestures"] <= 0.5 * r["without_gestures"] if r["without_gestures"] else
            r["with_gestures"] == 0)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
