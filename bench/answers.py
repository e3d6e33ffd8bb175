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
- ``placed_rate`` (baseline, same model): the typical utterance said at the predicted place,
  as recorded, without product slots filled from the table (what the robot said before
  :mod:`netrobot.learning.slots`).

``--changed-products``: the model is trained on the shop as it is; then every attribute value
of every product, brand and model included, is changed and one product added, **in the site
only** (:func:`changed_site`), and the held-out interactions are simulated in the changed shop
(its shopkeepers state the new values). The model is not retrained: it is only given the new
table (``ShopkeeperModel.use_products``), as a robot whose site file was edited.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import msgspec

from netrobot.learning.labels import place_of
from netrobot.learning.model import ShopkeeperModel, read_inputs
from netrobot.learning.rows import ActionPair
from netrobot.shop.site import Product, Site, check_site
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import Scenario, load_scenario

NARROW_INTENTS = ("ask_price", "ask_zoom")


def _shop(kind: str) -> Scenario:
    shop = load_scenario("camera-shop")
    return shop.narrowed(NARROW_INTENTS if kind == "narrow" else
                         [i.id for i in shop.dialogue.intents])


def _changed(value: str, other: str, k: int) -> str:
    """Another value for an attribute: another product's, or (when that is the same or
    either contains the other) the old one with its numbers moved and a word added."""
    if other.lower() not in value.lower() and value.lower() not in other.lower():
        return other
    bumped = re.sub(r"\d+", lambda m: str(int(m.group()) + 7 + k), value)
    return bumped if bumped != value else f"the new {value}"


def changed_site(site: Site) -> Site:
    """The same shop with every product's brand, model and attribute values changed (each
    product takes the next one's, see :func:`_changed`) and one product added that is on no
    display."""
    products = site.products
    changed = []
    for k, p in enumerate(products):
        nxt = products[(k + 1) % len(products)]
        changed.append(Product(
            id=p.id, brand=_changed(p.brand, nxt.brand + " Imaging", k),
            model=_changed(p.model, f"{nxt.model} Mark {k + 2}", k),
            attributes={a: _changed(v, nxt.attributes.get(a, v), k)
                        for a, v in p.attributes.items()}))
    first = products[0]
    changed.append(Product(id="fujifilm", brand="Fujifilm", model="X100V",
                           attributes={a: f"the Fujifilm {v}" for a, v in
                                       first.attributes.items()}))
    return check_site(msgspec.structs.replace(site, products=changed), "changed site")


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
    p.add_argument("--changed-products", action="store_true",
                   help="Test in the shop with every product value changed (not retrained).")
    args = p.parse_args(argv)
    shop = _shop(args.shop)
    tested = shop.in_site(changed_site(shop.site)) if args.changed_products else shop
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="netrobot-answers-") as tmp:
        print(f"simulating {args.train} + {args.test} interactions ...", file=sys.stderr)
        [train] = simulate_to_mcap(shop, Path(tmp) / "train.mcap", interactions=args.train,
                                   seed=args.seed, progress=True).paths
        [test] = simulate_to_mcap(tested, Path(tmp) / "test.mcap", interactions=args.test,
                                  seed=args.seed + 1000, progress=True).paths
        data = read_inputs([str(train)], shop.site, tracks="truth", progress=False)
        held_out = read_inputs([str(test)], tested.site, tracks="truth", progress=False).rows
    print("training ...", file=sys.stderr)
    model = ShopkeeperModel(kind="improved", site=shop.site.name, stops=data.stops,
                            products=shop.site.products).fit(data.rows)
    model.use_products(tested.site.products)  # the site file as it is now
    right, n = _score(tested, model, held_out, lambda q: q.utterance)
    placed, _ = _score(tested, model, held_out,
                       lambda q: model.utterance(q.speech_cluster, place_of(q.action)))
    unplaced, _ = _score(tested, model, held_out, lambda q: model.utterance(q.speech_cluster))
    if args.changed_products:
        result = {
            "shop": args.shop, "changed_products": True, "train_interactions": args.train,
            "test_interactions": args.test, "questions": n, "right_answers": right,
            "right_answer_rate": round(right / n, 4) if n else None,
            "placed_rate": round(placed / n, 4) if n else None,
            "unplaced_rate": round(unplaced / n, 4) if n else None,
            "templates": len(model.slots_.templates_) if model.slots_ else 0,
            "speech_clusters": int(model.clusterer.n_clusters_),
            "wall_s": round(time.perf_counter() - started, 1),
        }
        print(json.dumps(result), flush=True)
        return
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
        "placed_rate": round(placed / n, 4) if n else None,
        "unplaced_rate": round(unplaced / n, 4) if n else None,
        "turn_context_rate": round(with_turn / n, 4) if n else None,
        "nb_rate": round(with_nb / n, 4) if n else None,
        "speech_clusters": int(model.clusterer.n_clusters_),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
