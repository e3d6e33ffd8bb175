"""What a predictor predicts: the shopkeeper's response as a class label, and how labels are
saved.

A response (paper section IV) is a speech element (a cluster of shopkeeper utterances, said
as that cluster's typical utterance) plus a target interaction state (formation and its
target) and a target location: :class:`ResponseLabel`. Predictors do not care what their
class labels are (any hashable); saved models store them with :func:`encode_labels`.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from netrobot.learning.rows import NONE, ActionPair


class ResponseLabel(NamedTuple):
    """The class a predictor predicts: the shopkeeper's response as a speech element and a
    target formation at a location (what the robot does next; on the bus it becomes a
    :class:`netrobot.messages.ResponseLabel`)."""

    speech: str
    """Speech cluster id; :data:`NONE` for "say nothing"."""
    formation: str
    formation_target: str
    location: str

    @property
    def spatial(self) -> tuple[str, str, str]:
        """(out_formation, out_formation_target, out_shopkeeper_location)."""
        return (self.formation, self.formation_target, self.location)


def spatial_target(row: ActionPair) -> tuple[str, str, str]:
    """The spatial half of the shopkeeper's recorded response."""
    return (row.out_formation, row.out_formation_target, row.out_shopkeeper_location)


def spatial_of(label: Hashable) -> tuple[str, str, str] | None:
    """The spatial target of a robot-action label, or None for labels that have none."""
    if isinstance(label, ResponseLabel):
        return label.spatial
    if isinstance(label, tuple) and len(label) == 4:
        return (label[1], label[2], label[3])
    return None


def place_of(action: ResponseLabel) -> str:
    """Where a response is grounded: the formation's target (the product presented), else
    the shopkeeper's location."""
    return action.formation_target if action.formation_target != NONE else action.location



def encode_labels(labels: Sequence[Hashable]) -> dict[str, Any]:
    """Class labels as JSON: ``{"kind": ..., "values": [...]}``.

    Kinds: ``"str"``, ``"int"``, ``"robot_action"`` (a :class:`ResponseLabel`: a list of its
    4 strings; the tag is the name saved models have always used) and ``"tuple"`` (plain
    tuples of strings, e.g. spatial targets). Mixed kinds are refused.
    """
    values = list(labels)
    kinds = {_label_kind(v) for v in values}
    if len(kinds) > 1:
        raise TypeError(f"cannot encode labels of mixed kinds {sorted(kinds)}")
    kind = kinds.pop() if kinds else "str"
    if kind in ("robot_action", "tuple"):
        return {"kind": kind, "values": [[str(x) for x in v] for v in values]}  # type: ignore[union-attr]
    return {"kind": kind, "values": values}


def decode_labels(encoded: Mapping[str, Any]) -> list[Hashable]:
    """Inverse of :func:`encode_labels`."""
    kind, values = encoded["kind"], encoded["values"]
    if kind == "robot_action":
        return [ResponseLabel(*v) for v in values]
    if kind == "tuple":
        return [tuple(v) for v in values]
    if kind == "int":
        return [int(v) for v in values]
    if kind == "str":
        return [str(v) for v in values]
    raise ValueError(f"unknown label kind {kind!r}")


def _label_kind(label: Hashable) -> str:
    if isinstance(label, tuple) and all(isinstance(x, str) for x in label):
        return "robot_action" if isinstance(label, ResponseLabel) else "tuple"
    if isinstance(label, str):
        return "str"
    if isinstance(label, int | np.integer) and not isinstance(label, bool):
        return "int"
    raise TypeError(f"cannot serialise class label {label!r} ({type(label).__name__})")
