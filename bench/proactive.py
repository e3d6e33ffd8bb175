"""Initiative benchmark: does the trained robot take the initiative where a proactive
shopkeeper does, and leave it where a passive one does (issue 17)?

Two shops are simulated, one whose shopkeeper is always proactive (approaches a customer who
browses in silence and offers help, once) and one always passive (waits to be called):
``--train`` interactions for training and ``--test`` others (another seed) held out, in the
camera shop whose customers ask about price and zoom, recognition perfect. A model is trained
on each, and each held-out interaction is replayed causally, turn by turn
(``predict_trial(online=True)``) through the rows of the online row builder, yields included.

- A **robot-initiated act** is a prediction that speaks and presents a product (its target)
  where the customer's last action was a walk (a motion start, or a yield after one), not an
  utterance.
- A **shopkeeper initiative** (ground truth, the simulator's ``truth/*``, for scoring only) is
  a shopkeeper utterance about a product that answers no customer utterance (an offer of
  help to a customer browsing in silence, an introduction on arriving at a product): its
  time is the start of the approach when the shopkeeper walked over to a customer standing
  there (else the utterance's start), its target the product.
- ``initiative_precision`` / ``initiative_recall``: robot-initiated acts within ``--window``
  (2 s) of a shopkeeper initiative with the same target, one to one.
- ``false_initiatives_per_interaction``: robot-initiated acts of the model trained and tested
  with the passive shopkeeper towards a customer who has not said a word yet in the
  interaction (the passive shopkeeper waits to be called; once called it follows the
  customer and may introduce the next product unasked, which is not a false initiative),
  per held-out interaction. ``passive_unmatched_per_interaction``: every robot-initiated
  act there that matches none of the passive shopkeeper's own (a stricter figure: an
  introduction the shopkeeper happened not to make counts).
- Baseline in the same run (``baseline_*``): the same model and data without yield actions
  (rows built with ``yield_s=None``), the robot as it was.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import msgspec

from netrobot import codec
from netrobot.keys import ROOT
from netrobot.learning.evaluation import read_truth_events
from netrobot.learning.initiative import YIELD_S
from netrobot.learning.model import Prediction, ShopkeeperModel, read_inputs
from netrobot.learning.rows import NONE, ActionPair
from netrobot.messages import InteractionEvent, TrueUtterance
from netrobot.recording.reader import read_messages
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import Scenario, load_scenario

INTENTS = ("ask_price", "ask_zoom")


def shop(style: str) -> Scenario:
    """The narrow camera shop with a shopkeeper of one style only."""
    base = load_scenario("camera-shop").narrowed(INTENTS)
    share = 1.0 if style == "proactive" else 0.0
    return msgspec.structs.replace(
        base, behaviour=msgspec.structs.replace(base.behaviour, proactive_share=share))


def trial_start_ns(trial: str) -> int:
    """When an interaction began: the online builder names it ``C<track>-<start ms>``."""
    return int(trial.rsplit("-", 1)[1]) * 1_000_000


def robot_initiatives(rows: list[ActionPair], predictions: list[Prediction]
                      ) -> list[tuple[int, str, bool]]:
    """(stamp ns, product, uncalled) of every robot-initiated act (module docstring): speech
    and a presented product, predicted where the customer's last action (a yield aside,
    which is being still, not acting) was a walk, as for the shopkeeper's; ``uncalled``:
    the customer had not said a word yet in the interaction."""
    out = []
    last: dict[str, ActionPair] = {}
    spoke: set[str] = set()
    for row, p in zip(rows, predictions, strict=True):
        if not row.customer_yield:
            last[row.trial] = row
        before = last.get(row.trial)
        if before is None or before.customer_speech != NONE:
            spoke.add(row.trial)
            continue  # the customer spoke last: an answer, not an initiative
        if p.utterance and p.formation == "PRESENT_X":
            out.append((trial_start_ns(row.trial) + int(row.timestamp_s * 1e9), p.target,
                        row.trial not in spoke))
    return out


def shopkeeper_initiatives(path: Path) -> list[tuple[int, str]]:
    """(stamp ns, product) of every shopkeeper utterance about a product that answers no
    customer utterance (the customer's last event before it was a walk or a stop: an offer
    of help, an introduction on arrival), from the start of the approach when the
    shopkeeper walked over to a customer standing there, else (following a walking
    customer, already there) from the utterance's start."""
    utterances = []
    for msg in read_messages([path], topics=[f"{ROOT}/*/truth/utterance/*"],
                             include_invalid=False):
        u = codec.decode_json(msg.data, msg.schema_name, key=msg.topic)
        if isinstance(u, TrueUtterance):
            utterances.append(u)
    by_interaction: dict[str, list[InteractionEvent]] = defaultdict(list)
    for e in read_truth_events([path]):
        by_interaction[e.interaction_id].append(e)
    out = []
    for u in sorted(utterances, key=lambda u: u.start_ns):
        if u.role != "shopkeeper" or u.product is None:
            continue
        before = [e for e in by_interaction[u.interaction_id] if e.stamp_ns < u.start_ns]
        customer = [e for e in before if e.role == "customer"]
        if not customer or customer[-1].event == "speech":
            continue  # an answer, not an initiative
        walks = [e for e in before if e.role == "shopkeeper" and e.event == "motion_start"
                 and e.stamp_ns >= customer[-1].stamp_ns and customer[-1].event == "stop"]
        out.append((walks[-1].stamp_ns if walks else u.start_ns, u.product.upper()))
    return out


def match(robot: list[tuple[int, str, bool]], truth: list[tuple[int, str]], window_s: float
          ) -> int:
    """Pairs (one to one, nearest first) of a robot act and a shopkeeper initiative with the
    same target within ``window_s``."""
    pairs = sorted((abs(r[0] - t[0]), i, j) for i, r in enumerate(robot)
                   for j, t in enumerate(truth) if r[1] == t[1])
    used_r: set[int] = set()
    used_t: set[int] = set()
    for gap, i, j in pairs:
        if gap <= window_s * 1e9 and i not in used_r and j not in used_t:
            used_r.add(i)
            used_t.add(j)
    return len(used_r)


def _predict(model: ShopkeeperModel, rows: list[ActionPair]) -> list[Prediction]:
    by_trial: dict[str, list[int]] = defaultdict(list)
    for k, r in enumerate(rows):
        by_trial[r.trial].append(k)
    out: list[Prediction | None] = [None] * len(rows)
    for idx in by_trial.values():
        for k, p in zip(idx, model.predict_trial([rows[i] for i in idx], online=True),
                        strict=True):
            out[k] = p
    return out  # type: ignore[return-value]


def run(style: str, tmp: Path, args: argparse.Namespace) -> dict[str, object]:
    scenario = shop(style)
    print(f"{style}: simulating {args.train} + {args.test} interactions ...", file=sys.stderr)
    [train] = simulate_to_mcap(scenario, tmp / f"{style}-train.mcap", interactions=args.train,
                               seed=args.seed, progress=False).paths
    [test] = simulate_to_mcap(scenario, tmp / f"{style}-test.mcap", interactions=args.test,
                              seed=args.seed + 1000, progress=False).paths
    truth = shopkeeper_initiatives(test)
    out: dict[str, object] = {}
    for name, yield_s in (("", args.yield_s), ("baseline_", None)):
        print(f"{style}: training{' without yields' if yield_s is None else ''} ...",
              file=sys.stderr)
        data = read_inputs([str(train)], scenario.site, yield_s=yield_s)
        held_out = read_inputs([str(test)], scenario.site, stops=data.stops,
                               yield_s=yield_s).rows
        model = ShopkeeperModel(kind="improved", site=scenario.site.name, stops=data.stops,
                                products=scenario.site.products, yield_s=yield_s
                                ).fit(data.rows)
        robot = robot_initiatives(held_out, _predict(model, held_out))
        matched = match(robot, truth, args.window)
        out[f"{name}robot_initiatives"] = len(robot)
        out[f"{name}matched"] = matched
        out[f"{name}unmatched"] = len(robot) - matched
        out[f"{name}uncalled"] = sum(r[2] for r in robot)
        out[f"{name}yield_rows"] = sum(r.customer_yield for r in held_out)
    out["shopkeeper_initiatives"] = len(truth)
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--train", type=int, default=100, help="Training interactions per style.")
    p.add_argument("--test", type=int, default=30, help="Held-out interactions per style.")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--window", type=float, default=2.0, help="Seconds a match may be off.")
    p.add_argument("--yield-s", type=float, default=YIELD_S,
                   help="Stillness in silence before a yield, seconds.")
    args = p.parse_args(argv)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="netrobot-proactive-") as tmp:
        pro = run("proactive", Path(tmp), args)
        pas = run("passive", Path(tmp), args)

    def ratio(a: object, b: object) -> float | None:
        return round(int(a) / int(b), 4) if int(b) else None  # type: ignore[call-overload]

    result = {
        "train_interactions": args.train, "test_interactions": args.test,
        "window_s": args.window, "yield_s": args.yield_s,
        "initiative_precision": ratio(pro["matched"], pro["robot_initiatives"]),
        "initiative_recall": ratio(pro["matched"], pro["shopkeeper_initiatives"]),
        "false_initiatives_per_interaction": ratio(pas["uncalled"], args.test),
        "passive_unmatched_per_interaction": ratio(pas["unmatched"], args.test),
        "baseline_initiative_precision": ratio(pro["baseline_matched"],
                                               pro["baseline_robot_initiatives"]),
        "baseline_initiative_recall": ratio(pro["baseline_matched"],
                                            pro["shopkeeper_initiatives"]),
        "baseline_false_initiatives_per_interaction": ratio(
            pas["baseline_uncalled"], args.test),
        "proactive": pro, "passive": pas,
        "wall_s": round(time.perf_counter() - started, 1),
    }
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
