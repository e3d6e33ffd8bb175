"""train, evaluate, predict: learn the shopkeeper's job from recorded interactions.

Inputs are MCAP recordings (files, or directories of them; turned into action pairs with
:func:`netrobot.learning.model.read_inputs`) and camera-shop dataset CSVs, mixed freely.
None of these commands opens a bus session.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from netrobot.cli.options import site_option, skip_damaged_option, tracks_option
from netrobot.cli.paths import MODEL_OUTPUT, OUTPUT_DIR, OUTPUT_FILE_OR_STDOUT
from netrobot.keys import DEFAULT_SITE
from netrobot.recording.reader import DamageLog

PREDICTOR_CHOICES = ("improved", "faithful", "majority")
EVALUATED = {  # report name -> predictor factory name
    "majority": "majority",
    "faithful": "faithful",
    "improved": "improved",
    "logreg": "logreg",
    "knn_medoid": "knn_medoid",
    "nn_retrieval": "nn_retrieval",
}


def _clean(value: Any) -> Any:
    """JSON-safe metrics: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _read(inputs: tuple[str, ...], site: str, progress: bool, stops: Any = None,
          damage: DamageLog | None = None, yield_s: float | None = None,
          tracks: str = "perception", body_model: Path | None = None):
    from netrobot.learning.model import InputError, read_inputs

    cues = None
    if body_model is not None:  # the recordings' skeletons, as the gesture service sees them
        from netrobot.cli.body import recording_cues
        from netrobot.perception.body_model import BodyModel
        from netrobot.shop.site import load_site

        recognizer = BodyModel.load(body_model).gestures
        if recognizer is None:
            raise InputError(f"{body_model}: no gesture model in it")
        shop = load_site(site)
        cues = lambda files: recording_cues(files, recognizer, shop)  # noqa: E731
    data = read_inputs(inputs, site, stops=stops, tracks=tracks, progress=progress,
                       on_damage=damage, yield_s=yield_s, cues=cues)  # InputError: one line
    if data.site is not None:
        click.echo(data.summary(), err=True)
    if not data.rows:
        hint = ("" if data.people or data.site is None else
                f": no {tracks}/track samples (run 'netrobot perceive' on a recording of "
                "depth or detections first)")
        raise InputError(f"no action pairs in {', '.join(inputs)}{hint}")
    return data


def _factory(name: str) -> Callable[[], Any]:
    from netrobot.learning.evaluation import sklearn_models
    from netrobot.learning.model import make_predictor
    from netrobot.learning.retrieval import KnnMedoidRetrieval

    if name == "nn_retrieval":
        from netrobot.learning.baselines import NearestNeighbourRetrieval

        return NearestNeighbourRetrieval
    if name == "knn_medoid":
        return KnnMedoidRetrieval
    if name == "logreg":
        return sklearn_models()["logistic_regression"]
    return lambda: make_predictor(name)


def _cv(rows, names, folds: int, progress: bool) -> dict[str, Any]:
    from tqdm import tqdm

    from netrobot.learning.evaluation import CachedLabelers, cross_validate
    from netrobot.learning.model import make_labeler

    labelers = CachedLabelers(make_labeler)
    out: dict[str, Any] = {}
    for name in tqdm(names, desc="cross-validating", unit="model", disable=not progress):
        try:
            out[name] = cross_validate(rows, _factory(EVALUATED[name]), folds,
                                       make_labeler=labelers)
        except ValueError as exc:
            raise click.UsageError(f"--folds {folds}: {exc}") from exc
    return out


def plot_confusion(confusion: dict[str, Any], path: Path, title: str) -> Path:
    """The formation confusion matrix (rows actual, columns predicted) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np
    from matplotlib.figure import Figure

    labels = confusion["labels"]
    m = np.asarray(confusion["matrix"], dtype=float)
    share = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
    fig = Figure(figsize=(5.5, 4.8), dpi=100)
    ax = fig.add_subplot()
    im = ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel("predicted formation")
    ax.set_ylabel("actual formation")
    ax.set_title(title)
    for i in range(len(labels)):
        for j in range(len(labels)):
            ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center",
                    color="white" if share[i, j] > 0.5 else "black")
    fig.colorbar(im, ax=ax, label="share of actual")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


_inputs = click.argument("inputs", nargs=-1, required=True,
                         type=click.Path(path_type=str))
_site = site_option(help="The site of MCAP inputs (its places name the stop locations): a "
                    "shipped site's name or a site file.")
_tracks = tracks_option()
_progress = click.option("--progress/--no-progress", default=True, show_default=True,
                         help="Progress bars on stderr.")


@click.command()
@_inputs
@click.option("-o", "--output", type=MODEL_OUTPUT, required=True,
              help="Model directory to write, e.g. models/shopkeeper (a model there is "
                   "replaced).")
@click.option("--predictor", type=click.Choice(PREDICTOR_CHOICES), default="improved",
              show_default=True, help="Next-action model.")
@_site
@click.option("--folds", type=int, default=0, show_default=True,
              help="Also cross-validate (by trial) with this many folds; the manifest's "
                   "metrics are then CV metrics instead of training-set ones.")
@click.option("--name", help="Model name in the manifest (default: the directory name).")
@click.option("--yield-s", type=click.FloatRange(min=0.1, max=60.0), default=None,
              metavar="SECONDS",
              help="Learn the customer's yield: a customer standing still in silence this "
                   "long is a customer action the robot may answer (takes the initiative "
                   "as the recorded shopkeeper did); 1.0 is a good value. Default: no yields.")
@click.option("--gestures", "body_model", type=click.Path(path_type=Path),
              help="A body model ('netrobot teach -o DIR'): the recordings' skeletons give "
                   "the customers' nods, shakes and pointing as features.")
@_tracks
@_progress
@skip_damaged_option
def train(inputs: tuple[str, ...], output: Path, predictor: str, site: str, folds: int,
          name: str | None, yield_s: float | None, body_model: Path | None, tracks: str,
          progress: bool,
          damage: DamageLog | None) -> None:
    """Train a shopkeeper model from recordings (.mcap, directories) and/or dataset CSVs.

    Writes a versioned model directory: manifest.json (inputs with SHA-256, parameters,
    metrics), config.json, arrays.npz (no pickle), and, when trained from MCAP, the stop
    locations over the floor plan (stop_locations.png).
    """
    from netrobot.learning.model import ShopkeeperModel

    if folds < 0 or folds == 1:
        raise click.UsageError("--folds must be 0 (no cross-validation) or at least 2")
    t0 = time.perf_counter()
    data = _read(inputs, site, progress, damage=damage, yield_s=yield_s, tracks=tracks,
                 body_model=body_model)
    t_read = time.perf_counter() - t0
    model = ShopkeeperModel(kind=predictor,
                            site=data.site.name if data.site is not None else None,
                            stops=data.stops, yield_s=yield_s,
                            products=data.site.products if data.site is not None else None
                            ).fit(data.rows, progress=progress)
    t_fit = time.perf_counter() - t0 - t_read
    if folds:
        metrics = _cv(data.rows, [predictor], folds, progress)[predictor]
        metrics = {"kind": "cross_validation", **metrics}
    else:
        metrics = {"kind": "training_set", **model.score(data.rows)}
    stored = model.save(output, name=name, inputs=data.files, metrics=_clean(metrics),
                        parameters={"folds": folds, "inputs": list(inputs),
                                    "read_s": round(t_read, 3), "fit_s": round(t_fit, 3)})
    if data.stops is not None and data.stop_positions:
        from netrobot.learning.plots import plot_stop_clusters

        plot_stop_clusters(data.stops, data.site, data.stop_positions,
                           output / "stop_locations.png")
    click.echo(str(output))
    click.echo(
        f"{model.n_rows_} rows, {model.n_trials_} trials, {model.clusterer.n_clusters_} speech "
        f"clusters, {model.n_classes_} actions; version {stored.version}; "
        f"spatial accuracy {metrics['spatial_accuracy']:.3f} ({metrics['kind']}); "
        f"{time.perf_counter() - t0:.1f} s", err=True)


@click.command()
@_inputs
@click.option("--folds", type=int, default=5, show_default=True,
              help="Grouped (by trial) cross-validation folds.")
@click.option("--predictor", "predictors", type=click.Choice(tuple(EVALUATED)), multiple=True,
              help="Models to compare (repeatable; default: all).")
@_site
@click.option("-o", "--output", type=OUTPUT_DIR,
              help="Report directory: metrics.json and a formation confusion PNG per model.")
@_tracks
@_progress
@skip_damaged_option
def evaluate(inputs: tuple[str, ...], folds: int, predictors: tuple[str, ...], site: str,
             output: Path | None, tracks: str, progress: bool,
             damage: DamageLog | None) -> None:
    """Cross-validate predictors by trial; metrics JSON on stdout.

    Per model: spatial_accuracy (output formation and target right), speech_similarity
    (TF-IDF cosine of the said and the actual utterance, over the rows where the
    shopkeeper spoke), speak_accuracy (speaks exactly when the shopkeeper spoke),
    action_accuracy, repeat-offer rates, the formation confusion matrix and per-fold values.
    """
    import orjson

    if folds < 2:
        raise click.UsageError("--folds must be at least 2")
    data = _read(inputs, site, progress, damage=damage, tracks=tracks)
    names = list(predictors) or list(EVALUATED)
    results = _cv(data.rows, names, folds, progress)
    report = _clean({
        "inputs": list(inputs),
        "n_rows": len(data.rows),
        "n_trials": len({r.trial for r in data.rows}),
        "people": {role: sum(p.role == role for p in data.people)
                   for role in sorted({p.role for p in data.people})},
        "folds": folds,
        "models": results,
    })
    text = orjson.dumps(report, option=orjson.OPT_INDENT_2)
    if output is not None:
        output.mkdir(parents=True, exist_ok=True)
        (output / "metrics.json").write_bytes(text + b"\n")
        for name, metrics in results.items():
            plot_confusion(metrics["formation_confusion"], output / f"confusion_{name}.png",
                           f"{name}: formations ({folds}-fold CV)")
    sys.stdout.buffer.write(text + b"\n")
    sys.stdout.flush()


@click.command()
@click.option("--model", "model_dir", required=True,
              type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="A model directory written by 'netrobot train'.")
@click.option("--input", "input_path", required=True,
              type=click.Path(exists=True, dir_okay=True, path_type=Path),
              help="Interactions to predict: a dataset .csv (or an .mcap recording).")
@click.option("-o", "--output", type=OUTPUT_FILE_OR_STDOUT,
              default=Path("-"), show_default=True, help="JSON-lines file ('-': stdout).")
@site_option(default=None, help="The site of an MCAP input (default: the model's site): a "
             "shipped site's name or a site file.")
@_tracks
def predict(model_dir: Path, input_path: Path, output: Path, site: str | None,
            tracks: str) -> None:
    """Predict the robot's next action for every row, causally (each row from its own
    inputs and the earlier rows of its trial only).

    One JSON line per row, in input order: row, trial, formation, target, location,
    utterance ("" when the robot stays silent).
    """
    import orjson

    from netrobot.learning.model import ShopkeeperModel

    model = ShopkeeperModel.load(model_dir)
    data = _read((str(input_path),), site or model.site or DEFAULT_SITE, False,
                 stops=model.stops, yield_s=model.yield_s, tracks=tracks)
    predictions = model.predict_trial(data.rows)
    lines = b"".join(
        orjson.dumps({"row": i, "trial": r.trial, "formation": p.formation,
                      "target": p.target, "location": p.location,
                      "utterance": p.utterance}) + b"\n"
        for i, (r, p) in enumerate(zip(data.rows, predictions, strict=True))
    )
    if str(output) == "-":
        sys.stdout.buffer.write(lines)
        sys.stdout.flush()
    else:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_bytes(lines)
        click.echo(f"{len(predictions)} predictions -> {output}", err=True)


COMMANDS = [train, evaluate, predict]
