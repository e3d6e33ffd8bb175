"""Answer benchmark: does the trained robot answer the question asked about the product at
hand ("right product, right attribute", issue 7's acceptance)?

A shop is simulated (``--shop narrow``: the camera shop whose customers ask only the price
and the zoom, the closed-loop test's shop; ``full``: every intent), ``--train`` interactions
for training and ``--test`` others (another seed) held out, recognition perfect so a wrong
answer is the model's fault. Each held-out customer question about one attribute whose
human answer names a product's value is replayed causally (``predict_trial(online=True)``,
the robot's way: each turn from the turns before it). The answer is right when it states
that product's value of the asked attribute (``Scenario.answers_right``).

- ``right_answer_rate``: the trained model as shipped (``right_answers`` / ``questions``).
- ``unplaced_rate`` (baseline, same model): the cluster's one typical utterance, not the
  typical utterance said at the predicted place (what ``placed_utterances`` adds).
- ``turn_context_rate`` (baseline): clusters of the shopkeeper's words joined with the
  customer turn they answer (``context_weight=1``, the clusterer's previous default).
- ``nb_rate`` (baseline): the speech element by the paper's naive Bayes
  (``speech_head="nb"``) instead of the linear head.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

from netrobot.learning.model import ShopkeeperModel, read_inputs
from netrobot.learning.rows import ActionPair
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import Scenario, load_scenario

NARROW_INTENTS = ("ask_price", "ask_zoom")


def _shop(kind: str) -> Scenario:
    shop = load_scenario("camera-shop")
    return shop.narrowed(NARROW_INTENTS if kind == "narrow" else
                         [i.id for i in shop.dialogue.intents])


def questions(shop: Scenario, rows: list[ActionPair]) -> list[tuple[int, str, str]]:
    """(row index, product, intent) of every attribute question whose human answer names
    one product's value of that attribute."""
    heard = {p.lower(): i for i in shop.dialogue.intents if i.attribute
             for p in i.paraphrases}
    out = []
    for k, r in enumerate(rows):
        intent = heard.get(r.customer_speech.lower())
        if intent is None:
            continue
        named = [p.id for p in shop.site.products if shop.answers_right(p.id, intent.id,
                                                                      r.shopkeeper_speech)]
        if len(named) == 1:
            out.append((k, named[0], intent.id))
    return out


def _score(shop: Scenario, model: ShopkeeperModel, rows: list[ActionPair],
           say: Callable[[object], str]) -> tuple[int, int]:
    by_trial: dict[str, list[int]] = defaultdict(list)
    for k, r in enumerate(rows):
        by_trial[r.trial].append(k)
    predictions: dict[int, object] = {}
    for idx in by_trial.values():
        for k, p in zip(idx, model.predict_trial([rows[i] for i in idx], online=True),
                        strict=True):
            predictions[k] = p
    asked = questions(shop, rows)
    right = sum(shop.answers_right(product, intent, say(predictions[k]))
                for k, product, intent in asked)
    return right, len(asked)




def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shop", choices=("narrow", "full"), default="narrow")
    p.add_argument("--train", type=int, default=50, help="Training interactions.")
    p.add_argument("--test", type=int, default=30, help="Held-out interactions.")
    p.add_argument("--seed", type=int, default=11)
    args = p.parse_args(argv)
    shop = _shop(args.shop)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="netrobot-answers-") as tmp:
        print(f"simulating {args.train} + {args.test} interactions ...", file=sys.stderr)
        [train] = simulate_to_mcap(shop, Path(tmp) / "train.mcap", interactions=args.train,
                                   seed=args.seed, progress=True).paths
        [test] = simulate_to_mcap(shop, Path(tmp) / "test.mcap", interactions=args.test,
                                  seed=args.seed + 1000, progress=True).paths
        data = read_inputs([str(train)], shop.site, progress=False)
        held_out = read_inputs([str(test)], shop.site, progress=False).rows
    print("training ...", file=sys.stderr)
    model = ShopkeeperModel(kind="improved", site=shop.site.name, stops=data.stops
                            ).fit(data.rows)
    right, n = _score(shop, model, held_out, lambda q: q.utterance)
    unplaced, _ = _score(shop, model, held_out, lambda q: model.utterance(q.speech_cluster))
    print("training with the customer turn in the clusters ...", file=sys.stderr)
    turn = ShopkeeperModel(kind="improved", site=shop.site.name, stops=data.stops,
                           clusterer_params={"context_weight": 1.0}).fit(data.rows)
    with_turn, _ = _score(shop, turn, held_out, lambda q: q.utterance)
    print("training with the naive Bayes speech element ...", file=sys.stderr)
    nb = ShopkeeperModel(kind="improved", site=shop.site.name, stops=data.stops,
                         predictor_params={"speech_head": "nb"}).fit(data.rows)
    with_nb, _ = _score(shop, nb, held_out, lambda q: q.utterance)
    result = {
        "shop": args.shop, "train_interactions": args.train, "test_interactions": args.test,
        "questions": n, "right_answers": right,
        "right_answer_rate": round(right / n, 4) if n else None,
        "unplaced_rate": round(unplaced / n, 4) if n else None,
        "turn_context_rate": round(with_turn / n, 4) if n else None,
        "nb_rate": round(with_nb / n, 4) if n else None,
        "speech_clusters": int(model.clusterer.n_clusters_),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
