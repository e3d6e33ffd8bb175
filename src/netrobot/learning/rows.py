"""Action pairs: one customer action and the shopkeeper's next action, as a flat row.

Every learning input meets here: the real camera-shop dataset (its CSV layout, described in
the reference group's ``ClusterSequence`` files) is read straight into :class:`ActionPair`,
and MCAP recordings are turned into the same rows by :mod:`netrobot.learning.episodes`.
So the predictor, its evaluation and ``netrobot predict`` see one format, whatever the source.

Discrete values are upper-case labels as in the dataset: locations (``DOOR``,
``SERVICE_COUNTER``, ``SONY``, ...), formations (``WAITING``, ``FACE_TO_FACE``,
``PRESENT_X``), ``NONE`` for "no value" (no motion, no speech, no target).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import msgspec

from netrobot.errors import NetrobotError

NONE = "NONE"
FORMATIONS = ("WAITING", "FACE_TO_FACE", "PRESENT_X")


class ActionPair(msgspec.Struct, frozen=True, kw_only=True):
    """The state when the customer acted, what they did, and what the shopkeeper did next."""

    trial: str
    """The interaction this row belongs to: split and cross-validate by it, never by row."""
    index: int = 0
    """Order of the row within its trial (the dataset's running INDEX)."""
    timestamp_s: float = 0.0
    shopkeeper_style: str = NONE
    """PROACTIVE or PASSIVE (the dataset's SHOPKEEPER column)."""
    customer_type: str = NONE
    # -- input: the state and the customer action -------------------------------------------
    formation: str = "WAITING"
    formation_target: str = NONE
    customer_from: str = NONE
    """Where a customer motion started (NONE: the customer did not start moving)."""
    customer_to: str = NONE
    customer_location: str = NONE
    shopkeeper_from: str = NONE
    shopkeeper_to: str = NONE
    shopkeeper_location: str = NONE
    customer_speech: str = NONE
    customer_yield: bool = False
    """The customer's action is a yield: standing still in silence (no motion, no speech;
    :mod:`netrobot.learning.initiative`)."""
    customer_gesture: str = NONE
    """NOD or SHAKE: a head gesture that was the action or came with its speech."""
    # -- output: the shopkeeper's next action --------------------------------------------
    out_formation: str = "WAITING"
    out_formation_target: str = NONE
    out_shopkeeper_location: str = NONE
    out_shopkeeper_from: str = NONE
    out_shopkeeper_to: str = NONE
    shopkeeper_speech: str = NONE
    # -- the dataset authors' own speech clusters (for comparison only) ---------------------
    reference_cluster: str = NONE
    reference_cluster_bad: bool = False


_CSV_COLUMNS = {  # ActionPair field -> dataset column
    "trial": "TRIAL",
    "index": "INDEX",
    "timestamp_s": "TIMESTAMP",
    "shopkeeper_style": "SHOPKEEPER",
    "customer_type": "CUSTOMER_TYPE",
    "formation": "SPATIAL_STATE",
    "formation_target": "STATE_TARGET",
    "customer_from": "CUSTOMER_FROM_MOTION",
    "customer_to": "CUSTOMER_TO_MOTION",
    "customer_location": "CUSTOMER_LOCATION",
    "shopkeeper_from": "SHOPKEEPER_FROM_MOTION",
    "shopkeeper_to": "SHOPKEEPER_TO_MOTION",
    "shopkeeper_location": "SHOPKEEPER_LOCATION",
    "customer_speech": "CUSTOMER_SPEECH",
    "customer_yield": "CUSTOMER_YIELD",
    "customer_gesture": "CUSTOMER_GESTURE",
    "out_formation": "OUTPUT_SPATIAL_STATE",
    "out_formation_target": "OUTPUT_STATE_TARGET",
    "out_shopkeeper_location": "OUTPUT_SHOPKEEPER_LOCATION",
    "out_shopkeeper_from": "OUTPUT_SHOPKEEPER_FROM_MOTION",
    "out_shopkeeper_to": "OUTPUT_SHOPKEEPER_TO_MOTION",
    "shopkeeper_speech": "SHOPKEEPER_SPEECH",
    "reference_cluster": "CLUSTER_ID_SHOPKEEPER",
    "reference_cluster_bad": "IS_BAD_CLUSTER_SHOPKEEPER",
}
REQUIRED_COLUMNS = ("TRIAL", "SPATIAL_STATE", "CUSTOMER_LOCATION", "SHOPKEEPER_LOCATION",
                    "CUSTOMER_SPEECH")


class DatasetError(NetrobotError):
    """An input file that is not in the camera-shop dataset layout."""


def _value(field: str, raw: str | None) -> object:
    text = (raw or "").strip()
    if field == "index":
        return int(text) if text else 0
    if field == "timestamp_s":
        return float(text) if text else 0.0
    if field == "reference_cluster_bad":
        return text.upper() == "BAD"
    if field == "customer_yield":
        return text.upper() in ("1", "TRUE", "YIELD")
    if field in ("customer_speech", "shopkeeper_speech"):
        return text if text else NONE
    return text.upper() if text else NONE


def read_interactions_csv(path: str | Path) -> list[ActionPair]:
    """Rows of a camera-shop dataset CSV, in file order; missing optional columns default."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = [c for c in REQUIRED_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise DatasetError(f"{path}: not a camera-shop interactions CSV, missing {missing}")
        present = {k: c for k, c in _CSV_COLUMNS.items() if c in reader.fieldnames}
        return [
            ActionPair(**{k: _value(k, row.get(c)) for k, c in present.items()})  # type: ignore[arg-type]
            for row in reader
        ]


def write_interactions_csv(rows: Iterable[ActionPair], path: str | Path) -> None:
    """The rows in the dataset layout, so recordings can be shared as the real data is."""
    with Path(path).open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(_CSV_COLUMNS.values()))
        writer.writeheader()
        for r in rows:
            out = {c: getattr(r, k) for k, c in _CSV_COLUMNS.items()}
            out["IS_BAD_CLUSTER_SHOPKEEPER"] = "BAD" if r.reference_cluster_bad else "0"
            out["CUSTOMER_YIELD"] = "1" if r.customer_yield else "0"
            writer.writerow(out)


def trials(rows: Sequence[ActionPair]) -> Iterator[list[ActionPair]]:
    """The rows grouped by trial, in order of first appearance, each in input order (the
    order the actions happened: "earlier rows" of a trial are the ones before)."""
    groups: dict[str, list[ActionPair]] = {}
    for r in rows:
        groups.setdefault(r.trial, []).append(r)
    yield from groups.values()
